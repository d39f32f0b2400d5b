/* HAL of an STM32F405/407 board (register level, no vendor library):
 *   link   USART1, PA9 TX / PA10 RX, 921600 8N1 (a USB-serial adapter, or the board's
 *          ST-LINK virtual COM port);
 *   timer  SysTick at 1 kHz with its counter read for microseconds (168 MHz core);
 *   ADC    ADC1 IN0..IN3 on PA0..PA3: force, p1, p2, p_s, 12 bit over 0..3.3 V behind the
 *          signal conditioning of docs/daq-bring-up.md (force +-10 V -> 0..3.3 V, pressures
 *          0..10 V -> 0..3.3 V); a code at either rail reads NaN (broken wire -> FAULT 4);
 *   valve  DAC1 on PA4, 0..3.3 V, into the bipolar output stage (0..3.3 V -> -10..+10 V at
 *          the amplifier input); PB0 drives the relay that connects the amplifier input
 *          (released: the input is held at 0 V, also when the board is unpowered);
 *   IWDG   the independent watchdog resets the MCU if the main loop hangs (~50 ms).
 * With HAL_PLANT=1 (the QEMU build, netduinoplus2) the ADC and DAC are the plant model of
 * src/plant.c, RCC is left alone (QEMU does not model it) and the clock is taken as 168 MHz.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "firmware.h"
#include "hal.h"
#include "hydrocli_config.h"
#if HAL_PLANT
#include "plant.h"
#endif

#define REG(addr) (*(volatile uint32_t *)(addr))
#define RCC 0x40023800u
#define FLASH_ACR REG(0x40023C00u)
#define GPIOA 0x40020000u
#define GPIOB 0x40020400u
#define USART1 0x40011000u
#define DAC 0x40007400u
#define ADC1 0x40012000u
#define IWDG 0x40003000u
#define SYST_CSR REG(0xE000E010u)
#define SYST_RVR REG(0xE000E014u)
#define SYST_CVR REG(0xE000E018u)

#define SYSCLK 168000000u
#define VALVE_SPAN 10.0 /* the output stage: +-10 V at the amplifier input */
#define VREF 3.3

static volatile uint32_t millis;
static int break_seen;

void SysTick_Handler(void);
void SysTick_Handler(void) { millis++; }

uint32_t hal_micros(void)
{
    uint32_t ms, cv;
    do {
        ms = millis;
        cv = SYST_CVR;
    } while (ms != millis);
    return ms * 1000u + (SYSCLK / 1000u - 1u - cv) / (SYSCLK / 1000000u);
}

static void clock_init(void)
{
#if !HAL_PLANT
    /* HSE 8 MHz -> PLL: M 8, N 336, P 2 -> 168 MHz; Q 7; APB1 /4, APB2 /2 */
    REG(RCC + 0x00) |= 1u << 16; /* HSEON */
    for (uint32_t i = 0; i < 1000000u && !(REG(RCC + 0x00) & (1u << 17)); i++) {
    }
    REG(RCC + 0x04) = 8u | (336u << 6) | (0u << 16) | (1u << 22) | (7u << 24);
    REG(RCC + 0x00) |= 1u << 24; /* PLLON */
    for (uint32_t i = 0; i < 1000000u && !(REG(RCC + 0x00) & (1u << 25)); i++) {
    }
    FLASH_ACR = 5u | (1u << 8) | (1u << 9) | (1u << 10); /* 5 WS, prefetch, caches */
    REG(RCC + 0x08) = (5u << 10) | (4u << 13) | 2u;    /* APB1 /4, APB2 /2, SW = PLL */
#endif
    REG(RCC + 0x30) |= 0x3u;               /* GPIOA, GPIOB */
    REG(RCC + 0x40) |= 1u << 29;           /* DAC */
    REG(RCC + 0x44) |= (1u << 4) | (1u << 8); /* USART1, ADC1 */
}

static void gpio_init(void)
{
    /* PA0..PA4 analog, PA9/PA10 AF7 (USART1) */
    REG(GPIOA + 0x00) = (REG(GPIOA + 0x00) & ~0x3C03FFu) | 0x3FFu | (2u << 18) | (2u << 20);
    REG(GPIOA + 0x24) = (REG(GPIOA + 0x24) & ~0xFF0u) | (7u << 4) | (7u << 8);
    REG(GPIOB + 0x00) = (REG(GPIOB + 0x00) & ~0x3u) | 1u; /* PB0 output: the valve relay */
    REG(GPIOB + 0x18) = 1u << 16;                           /* released */
}

static void periph_init(void)
{
    REG(USART1 + 0x08) = 84000000u / 921600u;                  /* BRR at APB2 84 MHz */
    REG(USART1 + 0x0C) = (1u << 13) | (1u << 3) | (1u << 2); /* UE, TE, RE */
    REG(DAC + 0x00) = 1u;                                      /* EN1 */
    REG(ADC1 + 0x10) = 0xFFFu;                                  /* IN0..IN3: 84 cycles */
    REG(ADC1 + 0x08) = 1u;                                      /* ADON */
    SYST_RVR = SYSCLK / 1000u - 1u;
    SYST_CVR = 0;
    SYST_CSR = 7u; /* processor clock, interrupt, enable */
    REG(IWDG + 0x00) = 0x5555u;
    REG(IWDG + 0x04) = 0u;   /* /4: 8 kHz */
    REG(IWDG + 0x08) = 400u; /* 50 ms */
    REG(IWDG + 0x00) = 0xCCCCu;
}

void hal_idle(uint32_t until_us, int tx_pending)
{
    REG(IWDG + 0x00) = 0xAAAAu;
    while ((int32_t)(hal_micros() - until_us) < 0) {
        uint32_t sr = REG(USART1 + 0x00);
        if ((sr & (1u << 5)) || (tx_pending && (sr & (1u << 7))))
            return;
    }
}

size_t hal_uart_read(uint8_t *buf, size_t n)
{
    size_t i = 0;
    uint32_t sr;
    while (i < n && ((sr = REG(USART1 + 0x00)) & (1u << 5))) {
        uint8_t b = (uint8_t)REG(USART1 + 0x04);
        if ((sr & (1u << 1)) && b == 0) /* framing error on a zero byte: a break */
            break_seen = 1;
        buf[i++] = b;
    }
    return i;
}

size_t hal_uart_write(const uint8_t *buf, size_t n)
{
    size_t i = 0;
    while (i < n && (REG(USART1 + 0x00) & (1u << 7)))
        REG(USART1 + 0x04) = buf[i++];
    return i;
}

int hal_link_lost(void)
{
    int was = break_seen;
    break_seen = 0;
    return was;
}

static int valve_on;
static double valve_volts;

#if HAL_PLANT
static plant_t plant;
static const double plant_par[PLANT_NPAR] = HYDROCLI_PLANT_PARAMS;
static const double plant_s0[PLANT_NSTATE] = HYDROCLI_PLANT_STATE0;
static const double sensor_gain[4] = HYDROCLI_SENSOR_GAIN;
static const double sensor_offset[4] = HYDROCLI_SENSOR_OFFSET;
static double h_step;
static int n_sub, first_tick;

void hal_run_start(double period)
{
    n_sub = (int)ceil(period / HYDROCLI_PLANT_DT_MAX - 1e-9);
    n_sub = n_sub < 1 ? 1 : n_sub;
    h_step = period / n_sub;
    memcpy(plant.par, plant_par, sizeof plant.par);
    memcpy(plant.s, plant_s0, sizeof plant.s);
    first_tick = 1;
}

void hal_adc_read(double volts[4])
{
    double v[4];
    if (!first_tick)
        plant_advance(&plant, valve_volts, h_step, n_sub);
    first_tick = 0;
    plant_read(&plant, v);
    for (int i = 0; i < 4; i++)
        volts[i] = (v[i] - sensor_offset[i]) / sensor_gain[i];
}
#else
void hal_run_start(double period) { (void)period; }

static double adc_volts(uint32_t ch, double lo, double hi)
{
    REG(ADC1 + 0x34) = ch;                   /* SQR3: one conversion of channel ch */
    REG(ADC1 + 0x08) |= 1u << 30;            /* SWSTART */
    for (uint32_t i = 0; i < 10000u && !(REG(ADC1 + 0x00) & 2u); i++) {
    }
    uint32_t code = REG(ADC1 + 0x4C) & 0xFFFu;
    if (code == 0 || code == 0xFFFu)
        return NAN; /* at a rail: open input or out of range */
    return lo + (hi - lo) * (double)code / 4095.0;
}

void hal_adc_read(double volts[4])
{
    volts[0] = adc_volts(0, -10.0, 10.0);
    for (uint32_t ch = 1; ch < 4; ch++)
        volts[ch] = adc_volts(ch, 0.0, 10.0);
}
#endif

void hal_valve_write(double volts)
{
    valve_volts = valve_on ? volts : 0.0;
    double code = (valve_volts / VALVE_SPAN + 1.0) * 0.5 * 4095.0 + 0.5;
    REG(DAC + 0x08) = (uint32_t)(code < 0.0 ? 0.0 : (code > 4095.0 ? 4095.0 : code));
}

void hal_valve_enable(int on)
{
    valve_on = on;
    if (!on)
        hal_valve_write(0.0);
    REG(GPIOB + 0x18) = on ? 1u : (1u << 16); /* BSRR: PB0 set / reset */
}

int hal_self_check(void) { return 0; }

size_t hal_tap_frame(uint8_t *frame, size_t len, size_t room, uint8_t type)
{
    (void)frame;
    (void)room;
    (void)type;
    return len;
}

int main(void)
{
    clock_init();
    gpio_init();
    periph_init();
    fw_run();
    return 0;
}
